# metrics.csv is always written; backend: the TorchRL logger that receives the same metrics.
backend: csv
