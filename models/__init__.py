"""The networks: darknet cfg parser, darknet-exact YOLOv4 modules, .weights I/O, decode, and the
Deep SORT appearance descriptor."""
