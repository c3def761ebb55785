name: Reacher-v5
