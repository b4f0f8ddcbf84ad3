"""blendatten's GL and UI side: shaders, rendering and (later) the posing tool window."""
