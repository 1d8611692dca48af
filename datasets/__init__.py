"""Detection datasets (YOLO txt, labelme, COCO), validation, conversion, augmentation, and
re-ID identity folders."""
