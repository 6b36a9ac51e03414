/****************************************************************************
* fairspline: MeshLab bridge plugin. GPL-3.0-or-later.                       *
* See filter_fairspline.h. The numeric work is done by the Python engine;    *
* this file only translates: parameters -> JSON, layer -> PLY, PLY -> layers. *
****************************************************************************/
#include "filter_fairspline.h"
#include "fairspline_catalogue.h"

#include <QDir>
#include <QElapsedTimer>
#include <QFile>
#include <QFileInfo>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QJsonValue>
#include <QProcess>
#include <QProcessEnvironment>
#include <QTemporaryDir>

#include <memory>
#include <vector>

#include <vcg/complex/append.h>
#include <wrap/io_trimesh/export_ply.h>
#include <wrap/io_trimesh/import_ply.h>

#ifndef FAIRSPLINE_DEFAULT_PYTHON
#define FAIRSPLINE_DEFAULT_PYTHON "python3"
#endif
#ifndef FAIRSPLINE_DEFAULT_PYTHONPATH
#define FAIRSPLINE_DEFAULT_PYTHONPATH ""
#endif
#ifndef FAIRSPLINE_DEFAULT_TIMEOUT
#define FAIRSPLINE_DEFAULT_TIMEOUT 600
#endif

namespace cat = fairspline_catalogue;

namespace {

#if FAIRSPLINE_MESHLAB_API >= 2022
typedef FilterPlugin FilterBase;
#else
typedef MeshFilterInterface FilterBase;
#endif

int classBit(const char *name)
{
#define FS_CLASS(c) if (qstrcmp(name, #c) == 0) return FilterBase::c;
	FS_CLASS(Selection) FS_CLASS(Cleaning) FS_CLASS(Remeshing) FS_CLASS(FaceColoring)
	FS_CLASS(VertexColoring) FS_CLASS(MeshColoring) FS_CLASS(MeshCreation) FS_CLASS(Smoothing)
	FS_CLASS(Quality) FS_CLASS(Layer) FS_CLASS(RasterLayer) FS_CLASS(Normal) FS_CLASS(Sampling)
	FS_CLASS(Texture) FS_CLASS(RangeMap) FS_CLASS(PointSet) FS_CLASS(Measure) FS_CLASS(Polygonal)
	FS_CLASS(Camera)
#undef FS_CLASS
	return FilterBase::Generic;
}

const cat::Filter *catalogueFilter(int id)
{
	return (id >= 0 && id < cat::nFilters) ? &cat::filters[id] : nullptr;
}

void addParameters(const cat::Filter &f, RichParameterList &par)
{
	for (int i = 0; i < f.nParams; ++i) {
		const cat::Param &p = f.params[i];
		const QString name = QString::fromUtf8(p.name);
		const QString desc = QString::fromUtf8(p.description);
		const QString tip = QString::fromUtf8(p.tooltip);
		switch (p.type) {
		case cat::P_BOOL: par.addParam(RichBool(name, p.defaultNumber != 0, desc, tip)); break;
		case cat::P_INT: par.addParam(RichInt(name, int(p.defaultNumber), desc, tip)); break;
		case cat::P_FLOAT: par.addParam(RichFloat(name, p.defaultNumber, desc, tip)); break;
		case cat::P_ENUM: {
			QStringList values;
			for (int k = 0; k < p.nChoices; ++k)
				values << QString::fromUtf8(p.choices[k]);
			par.addParam(RichEnum(name, int(p.defaultNumber), values, desc, tip));
			break;
		}
		}
	}
}

/** The dialog's values as the JSON object the bridge reads ({name: value}). */
bool parametersToJson(const cat::Filter &f, const RichParameterList &par, QJsonObject &out, QString &error)
{
	for (int i = 0; i < f.nParams; ++i) {
		const cat::Param &p = f.params[i];
		const QString name = QString::fromUtf8(p.name);
		if (!par.hasParameter(name)) {
			error = QString("parameter '%1' is missing").arg(name);
			return false;
		}
		switch (p.type) {
		case cat::P_BOOL: out[name] = par.getBool(name); break;
		case cat::P_INT: out[name] = par.getInt(name); break;
		case cat::P_FLOAT: out[name] = double(par.getFloat(name)); break;
		case cat::P_ENUM: {
			int k = par.getEnum(name);
			if (k < 0 || k >= p.nChoices) {
				QStringList values;
				for (int j = 0; j < p.nChoices; ++j)
					values << QString::fromUtf8(p.choices[j]);
				error = QString("parameter '%1' is choice %2; choose 0 to %3 (%4)")
				            .arg(name).arg(k).arg(p.nChoices - 1).arg(values.join(", "));
				return false;
			}
			out[name] = QString::fromUtf8(p.choices[k]);
			break;
		}
		}
	}
	return true;
}

/** What the run produced: log lines, an error, the layers read back and the measures. */
struct BridgeResult
{
	QString error;
	QStringList log;
	struct Layer { QString name; std::unique_ptr<CMeshO> mesh; int mask = 0; };
	std::vector<Layer> layers;
	QJsonObject measures;
};

QString lastLines(const QString &text, int n)
{
	QStringList lines = text.split(QChar(10), Qt::SkipEmptyParts);
	while (lines.size() > n)
		lines.removeFirst();
	return lines.join(" | ");
}

int timeoutSeconds(QStringList &log)
{
	const QByteArray env = qgetenv("FAIRSPLINE_TIMEOUT");
	if (!env.isEmpty()) {
		bool ok = false;
		double t = env.toDouble(&ok);
		if (ok && t > 0)
			return int(t + 0.999);
		log << QString("FAIRSPLINE_TIMEOUT=%1 is not a positive number of seconds; using %2 s")
		           .arg(QString::fromUtf8(env)).arg(FAIRSPLINE_DEFAULT_TIMEOUT);
	}
	return FAIRSPLINE_DEFAULT_TIMEOUT;
}

/** Runs the Python engine on mesh m. Never throws; r.error is empty on success. */
void runBridge(const cat::Filter &f, const QJsonObject &params, MeshModel &m, vcg::CallBackPos *cb,
               BridgeResult &r)
{
	QTemporaryDir tmp(QDir::tempPath() + "/fairspline-XXXXXX");  // removed when it goes out of scope
	if (!tmp.isValid()) {
		r.error = "cannot create a temporary folder in " + QDir::tempPath();
		return;
	}
	const QString inPath = tmp.filePath("input.ply");
	const QString outPath = tmp.filePath("output.ply");
	const QString paramsPath = tmp.filePath("params.json");
	const QString reportPath = tmp.filePath("report.json");

	// 1. the current layer -> binary PLY (vertices, faces, edges, colour, quality, camera)
	if (cb) cb(1, "fairspline: writing the layer");
	int mask = vcg::tri::io::Mask::IOM_VERTCOORD;
	if (m.cm.fn > 0) mask |= vcg::tri::io::Mask::IOM_FACEINDEX;
	if (m.cm.en > 0) mask |= vcg::tri::io::Mask::IOM_EDGEINDEX;
	if (m.hasDataMask(MeshModel::MM_VERTCOLOR)) mask |= vcg::tri::io::Mask::IOM_VERTCOLOR;
	if (m.hasDataMask(MeshModel::MM_VERTQUALITY)) mask |= vcg::tri::io::Mask::IOM_VERTQUALITY;
	if (m.cm.shot.IsValid()) mask |= vcg::tri::io::Mask::IOM_CAMERA;
	int err = vcg::tri::io::ExporterPLY<CMeshO>::Save(m.cm, qUtf8Printable(inPath), mask, true);
	if (err != 0) {
		r.error = QString("cannot write the layer to %1: %2").arg(inPath)
		              .arg(vcg::tri::io::ExporterPLY<CMeshO>::ErrorMsg(err));
		return;
	}
	{
		QFile pf(paramsPath);
		if (!pf.open(QIODevice::WriteOnly) || pf.write(QJsonDocument(params).toJson()) < 0) {
			r.error = "cannot write " + paramsPath;
			return;
		}
	}

	// 2. the interpreter and its environment
	QProcessEnvironment env = QProcessEnvironment::systemEnvironment();
	QString python = env.value("FAIRSPLINE_PYTHON");
	if (python.isEmpty())
		python = QString::fromUtf8(FAIRSPLINE_DEFAULT_PYTHON);
	const QString defaultPath = QString::fromUtf8(FAIRSPLINE_DEFAULT_PYTHONPATH);
	if (!defaultPath.isEmpty() && QFileInfo(defaultPath + "/fairspline").isDir()) {
		const QString old = env.value("PYTHONPATH");
		env.insert("PYTHONPATH", old.isEmpty() ? defaultPath : defaultPath + ":" + old);
	}
	env.insert("PYTHONUNBUFFERED", "1");
	const int timeout = timeoutSeconds(r.log);

	QProcess proc;
	proc.setProcessEnvironment(env);
	proc.setWorkingDirectory(tmp.path());
	const QStringList args = {"-m", "fairspline.doors.bridge", QString::fromUtf8(f.name),
	                          "--input", inPath, "--output", outPath,
	                          "--params", paramsPath, "--report", reportPath};
	proc.start(python, args);
	if (!proc.waitForStarted(30000)) {
		r.error = QString("cannot start the Python engine '%1': %2 (set FAIRSPLINE_PYTHON to an "
		                  "interpreter that can import fairspline)").arg(python, proc.errorString());
		return;
	}

	// 3. relay PROGRESS lines, collect stderr, enforce the timeout
	QElapsedTimer clock;
	clock.start();
	QByteArray outBuf, errBuf;
	int otherLines = 0;
	auto drain = [&]() {
		outBuf += proc.readAllStandardOutput();
		errBuf += proc.readAllStandardError();
		int nl;
		while ((nl = outBuf.indexOf('\n')) >= 0) {
			const QString line = QString::fromUtf8(outBuf.left(nl)).trimmed();
			outBuf.remove(0, nl + 1);
			if (line.startsWith("PROGRESS ")) {
				const QString rest = line.mid(9);
				const int sp = rest.indexOf(' ');
				bool ok = false;
				const double pct = (sp < 0 ? rest : rest.left(sp)).toDouble(&ok);
				const QString text = sp < 0 ? QString() : rest.mid(sp + 1);
				if (ok && cb)
					cb(qBound(0, int(5 + 0.9 * pct), 95), qUtf8Printable("fairspline: " + text));
			} else if (!line.isEmpty() && otherLines++ < 200) {
				r.log << "fairspline: " + line;
			}
		}
		if (outBuf.size() > (1 << 20)) outBuf.clear();            // a runaway line: drop it
		if (errBuf.size() > (1 << 20)) errBuf = errBuf.right(1 << 19);
	};
	bool timedOut = false;
	while (proc.state() != QProcess::NotRunning) {
		proc.waitForFinished(100);
		drain();
		if (clock.elapsed() > qint64(timeout) * 1000) {
			timedOut = true;
			proc.kill();
			proc.waitForFinished(10000);
			break;
		}
	}
	drain();
	if (!outBuf.isEmpty()) { outBuf += '\n'; drain(); }

	const QString stderrText = QString::fromUtf8(errBuf);
	QString errorLine;
	for (const QString &line : stderrText.split('\n'))
		if (line.startsWith("ERROR "))
			errorLine = line.mid(6).trimmed();
	if (timedOut) {
		r.error = QString("the Python engine did not finish within %1 s and was stopped "
		                  "(set FAIRSPLINE_TIMEOUT to allow longer)").arg(timeout);
		return;
	}
	if (proc.exitStatus() == QProcess::CrashExit) {
		r.error = QString("the Python engine crashed (%1)%2").arg(proc.errorString())
		              .arg(stderrText.trimmed().isEmpty() ? QString() : ": " + lastLines(stderrText, 3));
		return;
	}
	if (proc.exitCode() != 0) {
		r.error = !errorLine.isEmpty() ? errorLine
		          : QString("the Python engine failed with exit code %1%2").arg(proc.exitCode())
		                .arg(stderrText.trimmed().isEmpty() ? QString() : ": " + lastLines(stderrText, 5));
		return;
	}

	// 4. the report and the layers it lists; anything unexpected is an error, nothing is added yet
	if (cb) cb(96, "fairspline: reading the result");
	QFile rf(reportPath);
	if (!rf.open(QIODevice::ReadOnly)) {
		r.error = "the Python engine wrote no report (" + reportPath + ")";
		return;
	}
	QJsonParseError perr;
	const QJsonDocument doc = QJsonDocument::fromJson(rf.read(16 << 20), &perr);
	if (perr.error != QJsonParseError::NoError || !doc.isObject() || !doc.object().value("layers").isArray()) {
		r.error = "the Python engine's report is not valid: " +
		          (perr.error != QJsonParseError::NoError ? perr.errorString() : QString("no 'layers' list"));
		return;
	}
	const QJsonObject report = doc.object();
	const QJsonArray layers = report.value("layers").toArray();
	if (layers.isEmpty()) {
		r.error = "the Python engine returned no layer";
		return;
	}
	for (const QJsonValue &lv : layers) {
		const QJsonObject lo = lv.toObject();
		const QString file = QFileInfo(lo.value("file").toString()).fileName();  // only inside tmp
		if (file.isEmpty() || !QFileInfo(tmp.filePath(file)).isFile()) {
			r.error = QString("the Python engine's layer file '%1' is missing").arg(lo.value("file").toString());
			r.layers.clear();
			return;
		}
		BridgeResult::Layer layer;
		layer.name = lo.value("name").toString(file);
		layer.mesh.reset(new CMeshO);
		int loadMask = 0;
		int e = vcg::tri::io::ImporterPLY<CMeshO>::Open(*layer.mesh, qUtf8Printable(tmp.filePath(file)), loadMask);
		if (e != 0 && vcg::tri::io::ImporterPLY<CMeshO>::ErrorCritical(e)) {
			r.error = QString("the Python engine's layer '%1' is not a readable PLY: %2")
			              .arg(layer.name).arg(vcg::tri::io::ImporterPLY<CMeshO>::ErrorMsg(e));
			r.layers.clear();
			return;
		}
		const QJsonValue nv = lo.value("vertices");
		if (nv.isDouble() && int(nv.toDouble()) != layer.mesh->vn) {
			r.error = QString("the Python engine's layer '%1' has %2 vertices, its report says %3")
			              .arg(layer.name).arg(layer.mesh->vn).arg(int(nv.toDouble()));
			r.layers.clear();
			return;
		}
		layer.mask = loadMask;
		r.layers.push_back(std::move(layer));
	}
	r.measures = report.value("measures").toObject();
	// tmp (input, output, params, report) is removed here
}

/** Adds the result layers to the document (only after everything was read). */
void addLayers(MeshDocument &md, BridgeResult &r)
{
	for (BridgeResult::Layer &layer : r.layers) {
		MeshModel *mm = md.addNewMesh("", layer.name, true);
		const int mask = layer.mask | vcg::tri::io::Mask::IOM_VERTCOLOR | vcg::tri::io::Mask::IOM_VERTQUALITY;
#if FAIRSPLINE_MESHLAB_API >= 2022
		mm->enable(mask);
		vcg::tri::Append<CMeshO, CMeshO>::MeshCopy(mm->cm, *layer.mesh, false, true);
		mm->updateBoxAndNormals();
#else
		mm->Enable(mask);
		vcg::tri::Append<CMeshO, CMeshO>::MeshCopy(mm->cm, *layer.mesh, false, true);
		mm->UpdateBoxAndNormals();
#endif
		r.log << QString("fairspline: added layer '%1' (%2 vertices, %3 faces, %4 edges)")
		             .arg(layer.name).arg(mm->cm.vn).arg(mm->cm.fn).arg(mm->cm.en);
	}
	for (auto it = r.measures.begin(); it != r.measures.end(); ++it) {
		const QJsonValue v = it.value();
		const QString text = v.isDouble() ? QString::number(v.toDouble(), 'g', 10)
		                     : v.isString() ? v.toString()
		                     : v.isBool() ? QString(v.toBool() ? "true" : "false")
		                     : QString::fromUtf8(QJsonDocument(v.isArray() ? QJsonDocument(v.toArray())
		                                                                   : QJsonDocument(v.toObject())).toJson(QJsonDocument::Compact));
		r.log << QString("fairspline: %1 = %2").arg(it.key(), text);
	}
}

}  // namespace

FilterFairsplinePlugin::FilterFairsplinePlugin()
{
	for (int i = 0; i < cat::nFilters; ++i)
		typeList.push_back(i);
	for (auto tt : types())
		actionList.push_back(new QAction(filterName(tt), this));
}

QString FilterFairsplinePlugin::pluginName() const { return "FilterFairspline"; }

QString FilterFairsplinePlugin::filterName(FS_ID_TYPE id) const
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->menuName) : QString();
}

QString FilterFairsplinePlugin::filterInfo(FS_ID_TYPE id) const
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->info) : QString("Unknown filter");
}

#if FAIRSPLINE_MESHLAB_API >= 2022

QString FilterFairsplinePlugin::pythonFilterName(ActionIDType id) const
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->name) : QString();
}

FilterPlugin::FilterClass FilterFairsplinePlugin::getClass(const QAction *a) const
{
	const cat::Filter *f = catalogueFilter(ID(a));
	int c = 0;
	for (int i = 0; f && i < f->nClasses; ++i)
		c |= classBit(f->classes[i]);
	return FilterClass(c);
}

FilterPlugin::FilterArity FilterFairsplinePlugin::filterArity(const QAction *) const { return SINGLE_MESH; }
int FilterFairsplinePlugin::getPreConditions(const QAction *) const { return MeshModel::MM_NONE; }
int FilterFairsplinePlugin::postCondition(const QAction *) const { return MeshModel::MM_NONE; }

RichParameterList FilterFairsplinePlugin::initParameterList(const QAction *a, const MeshModel &)
{
	RichParameterList par;
	if (const cat::Filter *f = catalogueFilter(ID(a)))
		addParameters(*f, par);
	return par;
}

std::map<std::string, QVariant> FilterFairsplinePlugin::applyFilter(
	const QAction *action, const RichParameterList &par, MeshDocument &md,
	unsigned int &postConditionMask, vcg::CallBackPos *cb)
{
	const cat::Filter *f = catalogueFilter(ID(action));
	if (!f) wrongActionCalled(action);
	if (md.mm() == nullptr) throw MLException("fairspline: there is no current mesh layer");
	QJsonObject params;
	BridgeResult r;
	if (parametersToJson(*f, par, params, r.error))
		runBridge(*f, params, *md.mm(), cb, r);
	if (r.error.isEmpty())
		addLayers(md, r);
	for (const QString &line : r.log)
		log("%s", qUtf8Printable(line));
	if (!r.error.isEmpty()) {
		log(GLLogStream::WARNING, "fairspline error: %s", qUtf8Printable(r.error));
		throw MLException("fairspline: " + r.error);
	}
	postConditionMask = MeshModel::MM_NONE;
	std::map<std::string, QVariant> out;
	for (auto it = r.measures.begin(); it != r.measures.end(); ++it)
		out[it.key().toStdString()] = it.value().toVariant();
	if (cb) cb(100, "fairspline: done");
	return out;
}

MESHLAB_PLUGIN_NAME_EXPORTER(FilterFairsplinePlugin)

#else  // MeshLab 2020.09

QString FilterFairsplinePlugin::filterScriptFunctionName(FilterIDType id)
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->name) : QString();
}

MeshFilterInterface::FilterClass FilterFairsplinePlugin::getClass(QAction *a)
{
	const cat::Filter *f = catalogueFilter(ID(a));
	int c = 0;
	for (int i = 0; f && i < f->nClasses; ++i)
		c |= classBit(f->classes[i]);
	return FilterClass(c);
}

MeshFilterInterface::FILTER_ARITY FilterFairsplinePlugin::filterArity(QAction *) const { return SINGLE_MESH; }
int FilterFairsplinePlugin::getPreConditions(QAction *) const { return MeshModel::MM_NONE; }
int FilterFairsplinePlugin::postCondition(QAction *) const { return MeshModel::MM_NONE; }

void FilterFairsplinePlugin::initParameterSet(QAction *a, MeshModel &, RichParameterList &par)
{
	if (const cat::Filter *f = catalogueFilter(ID(a)))
		addParameters(*f, par);
}

bool FilterFairsplinePlugin::applyFilter(QAction *action, MeshDocument &md, const RichParameterList &par,
                                         vcg::CallBackPos *cb)
{
	const cat::Filter *f = catalogueFilter(ID(action));
	BridgeResult r;
	QJsonObject params;
	if (!f)
		r.error = "unknown filter " + action->text();
	else if (md.mm() == nullptr)
		r.error = "there is no current mesh layer";
	else if (parametersToJson(*f, par, params, r.error))
		runBridge(*f, params, *md.mm(), cb, r);
	if (r.error.isEmpty())
		addLayers(md, r);
	for (const QString &line : r.log)
		Log("%s", qUtf8Printable(line));
	if (!r.error.isEmpty()) {
		errorMessage = "fairspline: " + r.error;
		Log(GLLogStream::WARNING, "fairspline error: %s", qUtf8Printable(r.error));
		return false;
	}
	if (cb) cb(100, "fairspline: done");
	return true;
}

MESHLAB_PLUGIN_NAME_EXPORTER(FilterFairsplinePlugin)

#endif
