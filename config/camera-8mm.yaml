# Wrist camera with an 8 mm lens focused near 200 mm (image distance 8.33 mm = 1894 px).
image_size: [1600, 1200]
camera_matrix: [[1894.0, 0.0, 800.0], [0.0, 1894.0, 600.0], [0.0, 0.0, 1.0]]
dist_coeffs: [-0.09, 0.11, 0.0, 0.0, 0.0]
pixel_size_um: 4.4
