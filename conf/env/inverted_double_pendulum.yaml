name: InvertedDoublePendulum-v5
