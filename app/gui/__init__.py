"""The posing tool: one document state, edits that replace it, panels, the viewport, the window."""
