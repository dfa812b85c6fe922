# Default marker-to-CoR distances ||h|| (metres), one per centre of rotation.
# Measure them per subject where you can (skin + soft tissue over the joint, plus the marker
# radius); these defaults are typical dorsal distances for a 6.4 mm marker on an adult hand of
# about 0.184 m hand length. Keys are the 15 CoR names of docs/conventions.md.
thumb_cmc: 0.0120
thumb_mcp: 0.0110
thumb_ip: 0.0090
index_mcp: 0.0120
index_pip: 0.0100
index_dip: 0.0085
middle_mcp: 0.0120
middle_pip: 0.0100
middle_dip: 0.0085
ring_mcp: 0.0115
ring_pip: 0.0095
ring_dip: 0.0080
little_mcp: 0.0110
little_pip: 0.0090
little_dip: 0.0075
