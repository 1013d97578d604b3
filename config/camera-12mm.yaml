# Wrist camera of the thesis with its 12 mm lens focused near 300 mm (image distance 2833 px).
image_size: [1600, 1200]
camera_matrix: [[2833.0, 0.0, 800.0], [0.0, 2833.0, 600.0], [0.0, 0.0, 1.0]]
dist_coeffs: [-0.06, 0.08, 0.0, 0.0, 0.0]
pixel_size_um: 4.4
