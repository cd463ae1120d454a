// bvh_traverse.glsl — the body of a closest-hit / any-hit walk of a flattened
// 3D BVH (bvh backend), included inside a trace function. The includer has
// in scope: `nodes` (BvhNodeArray), `org`, `inv_dir`, `tmin`, `hit` (with a
// field `t`: the closest hit so far, tmax at the start), `any_hit`, and
// defines BVH_LEAF_TEST(J): tests primitive J of the leaf-ordered array,
// updates `hit` and returns true where it is hit closer.
// Nearest child first; stack entries keep their entry distance and are
// skipped once a closer hit is known.
{
    uint stack[BVH_STACK];
    float stack_t[BVH_STACK];
    uint top = 0u;
    uint node = 0u;
    float node_t = box_entry(nodes, 0u, org, inv_dir, tmin, hit.t);
    while (true) {
        if (node_t <= hit.t) {
            uint count = nodes.v[node].count, first = nodes.v[node].first;
            if (count > 0u) {
                for (uint j = 0u; j < count; ++j) {
                    if (BVH_LEAF_TEST(first + j) && any_hit) return hit;
                }
            } else {
                uint c0 = node + 1u, c1 = first;
                float e0 = box_entry(nodes, c0, org, inv_dir, tmin, hit.t);
                float e1 = box_entry(nodes, c1, org, inv_dir, tmin, hit.t);
                bool first_near = e0 <= e1;
                float far_t = first_near ? e1 : e0;
                // Never full: at most one entry a level waits.
                if (far_t < 3.0e38 && top < BVH_STACK) {
                    stack[top] = first_near ? c1 : c0;
                    stack_t[top] = far_t;
                    ++top;
                }
                node = first_near ? c0 : c1;
                node_t = first_near ? e0 : e1;
                continue;
            }
        }
        bool found = false;
        while (top > 0u && !found) {
            --top;
            node = stack[top];
            node_t = stack_t[top];
            found = node_t <= hit.t;
        }
        if (!found) break;
    }
}
