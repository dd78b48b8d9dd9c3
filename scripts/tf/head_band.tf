# value,r,g,b,a in the data's own units (data/headsq_64x64x93_int16.nhdr:
# 0..3926, raw CT numbers, air near 0: not HU). A soft-tissue window 60
# units wide: 4 levels of the 8-bit rescale (15.4 units a level), 62
# entries of the 16-bit table (0.96 units an entry).
0,0,0,0,0
1060,0,0,0,0
1090,1.0,0.85,0.6,0.25
1120,0,0,0,0
3926,0,0,0,0
