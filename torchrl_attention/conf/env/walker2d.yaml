name: Walker2d-v5
