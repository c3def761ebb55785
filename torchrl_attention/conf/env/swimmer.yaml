name: Swimmer-v5
