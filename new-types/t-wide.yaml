# Wicket type t-wide: 360 x 260 mm bags on two pins 280 mm apart, its pin line 5 mm in front of the
# marker (b = -5: nearer the pins the marker and its quiet zone would be printed past the bag's edge,
# which ends 30 mm beyond the pin line) and its pins 8 mm high. None of the shipped recipes has it: the
# twin's truth for teaching a type (`sim cell --types new-types`, docs/recipes.md "Teaching a new type").
name: t-wide
number: 102
marker: {dictionary: DICT_4X4_250, id: 102, size_mm: 30.0}
pins:
  a_mm: 140.0
  b_mm: -5.0
  search_region_mm: [70.0, 70.0]
  height_mm: 8.0
pin: {top_diameter_mm: 19.8, grip_offset_mm: 25.0, head_thickness_mm: 2.0, shaft_diameter_mm: 6.0}
wicket: {width_mm: 360.0, length_mm: 260.0}
payload_kg: 1.6
