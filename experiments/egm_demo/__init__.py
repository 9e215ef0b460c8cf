"""`vaf egm-demo`: the EGM link between the PC side and the virtual IRC5, measured on localhost."""
