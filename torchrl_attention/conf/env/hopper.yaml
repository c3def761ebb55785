name: Hopper-v5
