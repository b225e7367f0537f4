// converted by rtcl.to_pov from /work/shared/external-scenes/hmc-rayFiles-2015/snowman.ray
#version 3.7;
global_settings { assumed_gamma 1.0 ambient_light rgb <0, 0, 0> max_trace_level 3 adc_bailout 0.00392157 }
background { rgb <0, 0, 0.5> }
camera { perspective location <0, 0, 10> direction <0, 0, -494.545929> right <480, -0, 0> up <0, 360, 0> }
light_source { <692.820323, 692.820323, 682.820323> rgb <1, 1, 1> parallel point_at <0, 0, -10> }
sphere { <0, 0, -10>, 6 texture { pigment { rgb <1, 1, 1> } finish { ambient rgb <0, 0, 0> emission rgb <0, 0, 0> diffuse 1 brilliance 1 } } }
