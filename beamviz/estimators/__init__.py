"""CPU reference estimators: the float64 ground truth the GPU is checked against."""
