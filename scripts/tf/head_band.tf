# value,r,g,b,a in the data's own units (data/headsq_64x64x93_int16.nhdr:
# 0..3926). A soft-tissue window 60 units wide: 4 levels of the 8-bit
# rescale (15.4 units a level), 980 entries of the 16-bit table.
0,0,0,0,0
1060,0,0,0,0
1090,1.0,0.85,0.6,0.25
1120,0,0,0,0
3926,0,0,0,0
