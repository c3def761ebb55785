name: HalfCheetah-v5
