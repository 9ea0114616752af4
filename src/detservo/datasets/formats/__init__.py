"""File formats at the dataset boundary: darknet, YOLO, COCO (read and write)."""
