#version 330 core
// Depth alone: no colour to shade.

void main() {
}
