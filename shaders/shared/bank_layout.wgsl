// Shared declarations of the bank's GPU layout (see ARCHITECTURE.md, "Next: the GPU engine").
// Hypothesis state lives in one f32 storage buffer as structure-of-arrays columns, each `stride` long.
const COL_BX: u32 = 0u;
const COL_BY: u32 = 1u;
const COL_BZ: u32 = 2u;
const COL_P: u32 = 3u;   // prior variance P^- for the next sample [(rad/s)^2]
const COL_LW: u32 = 4u;  // log weight (normalised lazily, see Params.sub / floor_ln / post)
const COL_Q: u32 = 5u;
const COL_R: u32 = 6u;
const WG: u32 = 256u;

struct Params {
    n: u32,          // hypotheses in this chunk
    k: u32,          // samples in this block
    stride: u32,     // column stride of `state`
    _pad0: u32,
    sub: f32,        // previous block's ln Z
    floor_ln: f32,   // ln(floor), or -3.0e38 for no floor
    post: f32,       // previous block's ln S2 (second normalisation after the floor)
    _pad1: f32,
}
