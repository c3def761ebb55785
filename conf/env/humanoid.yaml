name: Humanoid-v5
