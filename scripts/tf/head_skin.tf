# value,r,g,b,a in the data's own units (0..3926, raw CT numbers, not
# HU): the skin surface as a
# step 40 units wide, opaque above.
0,0,0,0,0
560,0,0,0,0
600,1.0,0.82,0.70,0.95
3926,1.0,0.82,0.70,0.95
