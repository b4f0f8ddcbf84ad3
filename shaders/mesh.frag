#version 330 core
// Two-sided Blinn-Phong with a head light and a fill light; optional flat shading and heat map.

in vec3 v_position;
in vec3 v_normal;
in float v_heat;

uniform vec3 u_base_colour;
uniform bool u_flat;           // facet normals from screen-space derivatives
uniform bool u_heat_map;       // colour by v_heat instead of u_base_colour
uniform vec3 u_heat_ramp[3];   // still, half, most motion (app/renderer.py: HEAT_RAMP)

out vec4 out_colour;

vec3 heat_colour(float t) {
    t = clamp(t, 0.0, 1.0);
    return t < 0.5 ? mix(u_heat_ramp[0], u_heat_ramp[1], t * 2.0)
                   : mix(u_heat_ramp[1], u_heat_ramp[2], t * 2.0 - 1.0);
}

void main() {
    vec3 normal = u_flat ? cross(dFdx(v_position), dFdy(v_position)) : v_normal;
    normal = normalize(normal);
    vec3 to_eye = normalize(-v_position);
    if (dot(normal, to_eye) < 0.0) {
        normal = -normal;  // back faces (inside the mouth) lit like front faces
    }
    vec3 albedo = u_heat_map ? heat_colour(v_heat) : u_base_colour;
    vec3 key = normalize(vec3(0.3, 0.5, 1.0));
    vec3 fill = normalize(vec3(-0.6, -0.2, 0.5));
    float diffuse = max(dot(normal, key), 0.0) + 0.35 * max(dot(normal, fill), 0.0);
    float specular = pow(max(dot(normal, normalize(key + to_eye)), 0.0), 48.0);
    vec3 colour = albedo * (0.18 + 0.82 * diffuse) + 0.18 * specular;
    out_colour = vec4(pow(colour, vec3(1.0 / 2.2)), 1.0);
}
