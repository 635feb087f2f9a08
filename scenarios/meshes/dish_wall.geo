// 90 mm Petri dish (radius 45 mm, mm units), graded to 0.2 mm around the
// polyline (39.47,-14.36) -> (42,0) -> (39.47,14.36), 3 mm from the wall.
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
// Fine band: 0.14 mm (edges <= 0.2 mm) within 4 mm of the polyline (39.47,-14.36) -> (42,0) -> (39.47,14.36),
// growing linearly to 3 mm at 20 mm. The polyline is auxiliary geometry only
// (not embedded in the surface, not in a physical group, so not saved).
Point(101) = {39.47, -14.36, 0};
Point(102) = {42, 0, 0};
Point(103) = {39.47, 14.36, 0};
Line(101) = {101, 102};
Line(102) = {102, 103};
Field[1] = Distance;
Field[1].CurvesList = {101, 102};
Field[1].NumPointsPerCurve = 2000;
Field[2] = Threshold;
Field[2].InField = 1;
Field[2].SizeMin = 0.14;
Field[2].SizeMax = 3.0;
Field[2].DistMin = 4;
Field[2].DistMax = 20;
Background Field = 2;
// Only the field governs the element size (the wall's points do not).
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Physical Curve("wall", 1) = {1, 2, 3, 4};
Physical Surface("dish", 2) = {1};
