// converted by rtcl.to_pov from /work/shared/external-scenes/hmc-Tests2-2016/06.test_transform_refraction.ray
#version 3.7;
global_settings { assumed_gamma 1.0 ambient_light rgb <0.5, 0.5, 0.5> max_trace_level 6 adc_bailout 0.00392157 }
background { rgb <0, 0, 0> }
camera { perspective location <0, 0, 10> direction <0, 0, -311.769135> right <480, -0, 0> up <0, 360, 0> }
light_source { <0.5, -917.738816, 921.238816> rgb <0.100000001, 0.100000001, 0.200000003> parallel point_at <0.5, 1.5, 2> }
light_source { <-10, 10, 10> rgb <0.800000012, 0.800000012, 0.800000012> }
light_source { <10, 10, 10> rgb <1, 1, 1> }
sphere { <0, 3, 0>, 3 texture { pigment { rgb <1, 0, 1> } finish { ambient rgb <0, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 0.333333 phong_size 76.8 reflection { rgb <1, 0, 0> } } } matrix <1, 0, 0, 0, 1, 0, 0, 0, 1, 2, 2, 2> }
mesh { triangle { <5, 0, 3>, <-5, 0, 3>, <0, -5, 3> } texture { pigment { rgbf <0.5, 0.5, 0.5, 0.8> } finish { ambient rgb <0, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 } } interior { ior 1.4 } }
mesh { triangle { <6, 1, 1>, <-4, 1, 1>, <1, -4, 1> } texture { pigment { rgb <1, 0, 1> } finish { ambient rgb <0, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 0.666667 phong_size 76.8 reflection { rgb <1, 0, 1> } } } }
