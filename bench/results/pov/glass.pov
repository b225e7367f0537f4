// converted by rtcl.to_pov from /work/main/scenes/glass.ray
#version 3.7;
global_settings { assumed_gamma 1.0 ambient_light rgb <0.200000003, 0.200000003, 0.200000003> max_trace_level 6 adc_bailout 0.00392157 }
background { rgb <0.300000012, 0.400000006, 0.600000024> }
camera { perspective location <0, -8, 2> direction <0, 379.399689, -71.1374435> right <480, -0, 0> up <0, 66.3438721, 353.833984> }
light_source { <-3, -5, 6> rgb <1, 1, 1> }
box { <-1.75, 2.75, 0>, <-1.25, 3.25, 3> texture { pigment { rgb <0.800000012, 0.100000001, 0.100000001> } finish { ambient rgb <0.375000009, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 } } }
box { <-0.25, 2.75, 0>, <0.25, 3.25, 3> texture { pigment { rgb <0.800000012, 0.100000001, 0.100000001> } finish { ambient rgb <0.375000009, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 } } }
box { <1.25, 2.75, 0>, <1.75, 3.25, 3> texture { pigment { rgb <0.800000012, 0.100000001, 0.100000001> } finish { ambient rgb <0.375000009, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 } } }
sphere { <0, 0, 1>, 1 texture { pigment { rgbf <0.9, 0.95, 1, 0.9> } finish { ambient rgb <0, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 0.1 phong_size 115.2 reflection { rgb <0.100000001, 0.100000001, 0.100000001> } } } interior { ior 1.5 } }
box { <-0.0500000007, -0.899999976, -0.899999976>, <0.0500000007, 0.899999976, 0.899999976> texture { pigment { rgb <0.0500000007, 0.0500000007, 0.0500000007> } finish { ambient rgb <0, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 0.85 phong_size 115.2 reflection { rgb <0.850000024, 0.850000024, 0.850000024> } } } matrix <1, 0, 0, 0, 0.799999974, 0.599999995, 0, -0.599999995, 0.799999974, 3.20000005, 1.49999992, 0.999999964> }
mesh { triangle { <-6, -6, 0>, <6, -6, 0>, <6, 6, 0> } triangle { <-6, -6, 0>, <6, 6, 0>, <-6, 6, 0> } texture { pigment { rgb <0.800000012, 0.800000012, 0.800000012> } finish { ambient rgb <0.375000009, 0.375000009, 0.375000009> emission rgb <0, 0, 0> diffuse 1 brilliance 1 } } }
