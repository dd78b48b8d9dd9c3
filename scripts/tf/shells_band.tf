# value,r,g,b,a in stored units of `scripts/big_volume.sh N OUT u16`
# (the u8 field times 257): one shell value 400 units wide, 1.6 levels of
# the 8-bit field.
0,0,0,0,0
30000,0,0,0,0
30200,1.0,0.6,0.3,0.6
30400,0,0,0,0
65535,0,0,0,0
