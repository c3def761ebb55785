name: InvertedPendulum-v5
