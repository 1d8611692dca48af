"""ONNX export of the detector and descriptor with metadata, parity checks, quantisation and the
deployment bundle."""
