"""scc/models: the paper's models, one module each, cited by equation: UAV_A dynamics and LQR
(:mod:`.dynamics`), state sensing (:mod:`.sensing`), stability prediction (:mod:`.stability`),
UE positioning (:mod:`.positioning`), the scheduling quantities (:mod:`.scheduling`), the
finite-blocklength link (:mod:`.blocklength`), the channel (:mod:`.channel`) and the geometry
helpers (:mod:`.geometry`). They import nothing of the project above them."""
