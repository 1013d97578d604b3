# Wicket type s5-large: 500 x 300 mm bags on two pins 400 mm apart.
name: s5-large
number: 5
marker: {dictionary: DICT_4X4_250, id: 5, size_mm: 30.0}
pins:
  a_mm: 200.0
  b_mm: 5.0
  search_region_mm: [70.0, 70.0]
  height_mm: 12.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 500.0, length_mm: 300.0}
payload_kg: 2.8
