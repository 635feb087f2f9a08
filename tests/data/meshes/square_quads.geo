// Square [0,4] x [0,4] mm, 8 x 8 transfinite quadrilateral cells (Recombine).
Point(1) = {0, 0, 0};
Point(2) = {4, 0, 0};
Point(3) = {4, 4, 0};
Point(4) = {0, 4, 0};
Line(1) = {1, 2};
Line(2) = {2, 3};
Line(3) = {3, 4};
Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
Transfinite Curve {1, 2, 3, 4} = 9;
Transfinite Surface {1} = {1, 2, 3, 4};
Recombine Surface {1};
Physical Curve("wall", 1) = {1, 2, 3, 4};
Physical Surface("square", 2) = {1};
