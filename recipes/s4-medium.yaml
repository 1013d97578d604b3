# Wicket type s4-medium: 380 x 260 mm bags on two pins 280 mm apart.
name: s4-medium
number: 4
marker: {dictionary: DICT_4X4_250, id: 4, size_mm: 30.0}
pins:
  a_mm: 140.0
  b_mm: 0.0
  search_region_mm: [70.0, 70.0]
  height_mm: 10.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 380.0, length_mm: 260.0}
payload_kg: 2.0
