# Wicket type t-narrow: 240 x 200 mm bags on two pins 170 mm apart, its pins 12 mm behind the marker's
# pin line and standing 14 mm high. None of the shipped recipes has it: the twin's truth for teaching a
# type (`sim cell --types new-types`, docs/recipes.md "Teaching a new type").
name: t-narrow
number: 101
marker: {dictionary: DICT_4X4_250, id: 101, size_mm: 30.0}
pins:
  a_mm: 85.0
  b_mm: 12.0
  search_region_mm: [70.0, 70.0]
  height_mm: 14.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 240.0, length_mm: 200.0}
payload_kg: 1.0
