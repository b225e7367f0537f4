// converted by rtcl.to_pov from /work/shared/external-scenes/hmc-rayFiles-2015/9.refract.ray
#version 3.7;
global_settings { assumed_gamma 1.0 ambient_light rgb <0, 0, 0> max_trace_level 6 adc_bailout 0.00392157 }
background { rgb <0, 0, 0> }
camera { perspective location <-1, 0, 0> direction <311.769135, 0, 0> right <0, 0, 480> up <0, 360, 0> }
light_source { <1, 1, 1> rgb <1, 1, 1> }
light_source { <1, 0, -5> rgb <1, 1, 1> }
sphere { <0.5, 0, 0>, 0.5 texture { pigment { rgbf <0.7, 0.7, 0.7, 0.8> } finish { ambient rgb <0.142857147, 0.142857147, 0.142857147> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 0.7 phong_size 126.72 reflection { rgb <0.699999988, 0.699999988, 0.699999988> } } } interior { ior 1.2 } }
mesh { triangle { <3, -2, -1>, <3, -2, 3>, <3, 10, 1> } texture { pigment { rgb <0, 0, 1> } finish { ambient rgb <0, 0, 0.100000001> emission rgb <0, 0, 0> diffuse 1 brilliance 1 phong 1 phong_size 12.8 reflection { rgb <1, 1, 1> } } } }
