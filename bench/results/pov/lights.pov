// converted by rtcl.to_pov from /work/main/scenes/lights.ray
#version 3.7;
global_settings { assumed_gamma 1.0 ambient_light rgb <0.0500000007, 0.0500000007, 0.0500000007> max_trace_level 3 adc_bailout 0.00392157 }
background { rgb <0, 0, 0> }
camera { perspective location <0, -9, 6> direction <0, 321.180756, -214.120499> right <480, -0, 0> up <0, 199.692078, 299.538116> }
light_source { <451.546008, -301.030688, 1505.85339> rgb <0.25, 0.25, 0.300000012> parallel point_at <0, 0, 0.699999988> }
light_source { <-2.5, -1, 1.5> rgb <2.49999996, 1.50000004, 0.750000019> fade_distance 1.1547 fade_power 2 }
light_source { <2.5, 0, 5> rgb <0.400000006, 0.800000012, 1> spotlight point_at <2.5, 0, 4> radius 15 falloff 15 tightness 38.4 }
sphere { <-1.5, 0.5, 0.699999988>, 0.699999988 texture { pigment { rgb <0.800000012, 0.800000012, 0.800000012> } finish { ambient rgb <0.125, 0.125, 0.125> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 0.6 phong_size 89.6 reflection { rgb <0.600000024, 0.600000024, 0.600000024> } } } }
sphere { <2.5, 0.5, 0.699999988>, 0.699999988 texture { pigment { rgb <0.800000012, 0.800000012, 0.800000012> } finish { ambient rgb <0.125, 0.125, 0.125> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 0.6 phong_size 89.6 reflection { rgb <0.600000024, 0.600000024, 0.600000024> } } } }
mesh { triangle { <-8, -8, 0>, <8, -8, 0>, <8, 8, 0> } triangle { <-8, -8, 0>, <8, 8, 0>, <-8, 8, 0> } texture { pigment { rgb <0.699999988, 0.699999988, 0.699999988> } finish { ambient rgb <0.285714295, 0.285714295, 0.285714295> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 0.2 phong_size 38.4 reflection { rgb <0.200000003, 0.200000003, 0.200000003> } } } }
