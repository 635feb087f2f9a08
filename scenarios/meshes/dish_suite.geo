// 90 mm Petri dish (radius 45 mm, mm units), graded to 0.2 mm over the central
// box [-11, 11] x [-9, 9] mm: the path suite's box [-8, 8] x [-6, 6] mm
// (mpc::path_suite, 16 x 12 mm) plus a 3 mm margin for the droplet and the beam.
R = 45;
Point(1) = {0, 0, 0};
Point(2) = {R, 0, 0};
Point(3) = {0, R, 0};
Point(4) = {-R, 0, 0};
Point(5) = {0, -R, 0};
Circle(1) = {2, 1, 3};
Circle(2) = {3, 1, 4};
Circle(3) = {4, 1, 5};
Circle(4) = {5, 1, 2};
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
// Fine box: 0.14 mm (edges <= 0.2 mm) inside [-11, 11] x [-9, 9], growing
// linearly to 3 mm at 16 mm outside it (the Box field's transition layer).
Field[1] = Box;
Field[1].VIn = 0.14;
Field[1].VOut = 3.0;
Field[1].XMin = -11;
Field[1].XMax = 11;
Field[1].YMin = -9;
Field[1].YMax = 9;
Field[1].Thickness = 16;
Background Field = 1;
// Only the field governs the element size (the wall's points do not).
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Physical Curve("wall", 1) = {1, 2, 3, 4};
Physical Surface("dish", 2) = {1};
