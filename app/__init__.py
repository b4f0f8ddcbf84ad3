"""blendatten's GL and UI side: shaders, camera, renderer, the offscreen demo, the posing tool."""

import os

# Before numpy loads: OpenBLAS worker threads spin after each product and starve the software
# rasteriser's threads on small machines (measured: 60-70 ms a frame instead of 16 on 2 cores).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
