# Wicket type s7-maxi: 750 x 400 mm bags on two pins 640 mm apart.
name: s7-maxi
number: 7
marker: {dictionary: DICT_4X4_250, id: 7, size_mm: 30.0}
pins:
  a_mm: 320.0
  b_mm: 10.0
  search_region_mm: [80.0, 80.0]
  height_mm: 12.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 750.0, length_mm: 400.0}
payload_kg: 4.5
