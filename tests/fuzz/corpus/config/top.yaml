num_agents: 5
num_anchors: 1
map: two_room
