# The bare arena: walls only. For smoke tests and first learning runs.
name: empty
description: the bare 4.7 m arena, walls only
arena_half_width: 2.35
static_boxes: []
movers: []
