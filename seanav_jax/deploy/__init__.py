"""Deployment artefacts: a NumPy-only policy module and an ONNX graph built from the weights."""
