"""Training recipes: the darknet YOLOv4 loss and schedule, the descriptor's cosine metric
learning, checkpoints, DDP and evaluation."""
