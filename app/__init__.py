"""blendatten's GL and UI side: shaders, camera, renderer, the offscreen demo, the posing tool."""
