# Wicket type s6-xlarge: 620 x 340 mm bags on two pins 520 mm apart.
name: s6-xlarge
number: 6
marker: {dictionary: DICT_4X4_250, id: 6, size_mm: 30.0}
pins:
  a_mm: 260.0
  b_mm: 5.0
  search_region_mm: [80.0, 80.0]
  height_mm: 12.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 620.0, length_mm: 340.0}
payload_kg: 3.5
