# Wicket type s2-small: 260 x 200 mm bags on two pins 190 mm apart.
name: s2-small
number: 2
marker: {dictionary: DICT_4X4_250, id: 2, size_mm: 30.0}
pins:
  a_mm: 95.0
  b_mm: 0.0
  search_region_mm: [60.0, 60.0]
  height_mm: 10.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 260.0, length_mm: 200.0}
payload_kg: 1.2
