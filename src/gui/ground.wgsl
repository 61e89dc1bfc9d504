// The ground: one flat colour, darkened where the sun's shadow falls. A software renderer
// (lavapipe) spends most of a frame shading the ground with bevy's full PBR shader; this
// costs a fraction of it.
#import bevy_pbr::forward_io::VertexOutput
#import stackplay::sun::sun_light

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> colour: vec4<f32>;

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let lit = sun_light(in.world_position, in.world_normal);
    return vec4<f32>(colour.rgb * (0.62 + 0.38 * lit), 1.0);
}
