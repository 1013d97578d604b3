# Wicket type s3-compact: 320 x 230 mm bags on two pins 240 mm apart.
name: s3-compact
number: 3
marker: {dictionary: DICT_4X4_250, id: 3, size_mm: 30.0}
pins:
  a_mm: 120.0
  b_mm: 0.0
  search_region_mm: [70.0, 70.0]
  height_mm: 10.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 320.0, length_mm: 230.0}
payload_kg: 1.6
