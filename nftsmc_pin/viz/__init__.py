"""Figures of runs and studies, and the 3-D viewer (meshcat, the optional extra ``viz``)."""
