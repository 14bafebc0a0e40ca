min_balanced_accuracy: 0.8
max_false_alarms_per_min: 2.0
