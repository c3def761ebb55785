name: Ant-v5
