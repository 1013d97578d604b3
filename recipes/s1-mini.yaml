# Wicket type s1-mini: 190 x 160 mm bags on two pins 120 mm apart.
name: s1-mini
number: 1
marker: {dictionary: DICT_4X4_250, id: 1, size_mm: 30.0}
pins:
  a_mm: 60.0
  b_mm: 0.0
  search_region_mm: [50.0, 50.0]
  height_mm: 10.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 190.0, length_mm: 160.0}
payload_kg: 0.8
