// The ground: one flat colour, darkened where the sun's shadow falls. A software renderer
// (lavapipe) spends most of a frame shading the ground with bevy's full PBR shader; this
// costs a fraction of it.
#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings as view_bindings
#import bevy_pbr::mesh_view_types
#import bevy_pbr::shadows

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> colour: vec4<f32>;

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    var lit = 1.0;
    let n = view_bindings::lights.n_directional_lights;
    if (n > 0u && (view_bindings::lights.directional_lights[0].flags
            & mesh_view_types::DIRECTIONAL_LIGHT_FLAGS_SHADOWS_ENABLED_BIT) != 0u) {
        let view_z = dot(vec4<f32>(
            view_bindings::view.view_from_world[0].z,
            view_bindings::view.view_from_world[1].z,
            view_bindings::view.view_from_world[2].z,
            view_bindings::view.view_from_world[3].z
        ), in.world_position);
        lit = shadows::fetch_directional_shadow(0u, in.world_position, in.world_normal, view_z, in.position.xy);
    }
    return vec4<f32>(colour.rgb * (0.62 + 0.38 * lit), 1.0);
}
